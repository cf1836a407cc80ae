"""rollrl: learning-based rolling manipulation between two plates."""

__version__ = "0.1.0"
