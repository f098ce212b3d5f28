"""Generated scenarios: the course every generated scene shares, random pole forests, the clutter families
(walls, doors, pockets, U shapes, corridors, dense), and ``swarmpath forest``."""
