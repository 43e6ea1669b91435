"""The built-in evidence plans, as data files (``NAME.toml``): ``linkadapt evidence --plan NAME``.

Copy one and edit it to make your own; ``linkadapt evidence --plan path/to/mine.toml`` runs it.
"""
