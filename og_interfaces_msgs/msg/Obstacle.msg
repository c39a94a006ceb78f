# An obstacle of the plane, in the map frame: a disc or a convex polygon (a wall is a thin
# polygon). The robot (a disc of PlanningProblem.robot_radius) must keep clear of it
# (og_planner.core.models.obstacles). float64 everywhere: a problem's obstacles round-trip
# exactly through the message.
#
# (The field order puts the length of `vertices` 4 bytes past an 8-byte boundary, so that an
# empty `vertices` needs no alignment padding: Fast-CDR pads an empty float64[] and rosbags'
# CDR reader does not, and a disc recorded in a bag would otherwise be decoded shifted.)

uint8 DISC = 0
uint8 POLYGON = 1

# DISC: centre c [m] (|.| <= 1e6) and radius rho [m], 0 < rho <= 1e6. Unused (0) for a
# polygon.
float64 center_x
float64 center_y
float64 radius

# DISC or POLYGON; any other value is refused (naming obstacles[i].type).
uint8 type

# POLYGON: the corners, flat x0, y0, x1, y1, ... [m] (|.| <= 1e6): 3 to 64 corners of a
# strictly convex polygon in either order (the planner stores them counter-clockwise; no
# repeated or collinear corners). Empty for a disc.
float64[] vertices
