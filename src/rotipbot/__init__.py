"""rotipbot: thin, flexible object handling with rotatable vision-based tactile fingertips."""

__version__ = "0.1.0"
