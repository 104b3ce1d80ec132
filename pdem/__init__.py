"""pdem: a polyhedral discrete element model of polar sea ice."""

__version__ = "0.1.0"
