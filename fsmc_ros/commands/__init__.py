"""One module per ``fsmc`` command group; ``report`` is what they print."""
