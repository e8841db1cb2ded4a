"""How a driveline moves: the input plan (inputs as plain arrays) and the compiled stepping
kernel the engine runs between events."""
