"""Looking at recordings: the summary and its metrics, ``report``, ``replay``, the Foxglove export, plots."""
