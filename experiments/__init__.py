"""Entry points run as ``python -m experiments.<name>``; each writes its results into ``--out``."""
