"""reachmap: inverse-reachability maps and CAPM planning for mobile manipulators."""

__version__ = "0.1.0"
