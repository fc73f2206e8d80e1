# One step of a prefix-suffix plan: go to a point of interest and provide services there.

# Name of the point of interest.
string point
# Position of the point of interest [m].
geometry_msgs/Point position
# Services to provide at the point (a subset of the point's label).
string[] services
