"""The ``dpc`` command line."""
