"""Actions: the planning scene, the paper's action generator and the belief overlay."""
