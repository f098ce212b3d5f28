"""APF virtual leader: ``core`` plans (pure), ``node`` publishes it over Zenoh."""
