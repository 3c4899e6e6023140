"""State estimation: the extended high-gain + high-gain observer and its config."""
