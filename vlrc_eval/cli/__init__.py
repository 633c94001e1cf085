"""The click command line. Commands live one per module and are imported only when used."""
