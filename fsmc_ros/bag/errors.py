"""The one exception type of fsmc_ros.bag."""


class BagError(Exception):
    """A bag cannot be read or written; the message names the problem in one line."""
