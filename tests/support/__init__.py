"""What the tests share besides fixtures: fakes at the libraries' seams (a fake service context, fake
Crazyflies over cflib's UDP link), hostile inputs, the campaigns' runners, Zenoh helpers, the multi-host
test's probe."""
