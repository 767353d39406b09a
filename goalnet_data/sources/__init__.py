"""Source adapters: each turns one input format into :class:`goalnet_data.scene.Scene` records."""
