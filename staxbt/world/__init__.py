"""The shelf world: objects, the support tree and its stack rules, scene files, the scene
generator and the first-order model of a move. Nothing here knows about cameras or policies."""
