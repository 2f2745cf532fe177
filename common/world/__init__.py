"""The world the robots move in: obstacles on the floor and in the arm's workspace
(:mod:`common.world.obstacles`) and the clearance between them and the robots, measured
with coal (:mod:`common.world.clearance`)."""
