"""The chapter-4 gridworld: the world and its transition tables, the batched engine, the pure-Python reference."""
