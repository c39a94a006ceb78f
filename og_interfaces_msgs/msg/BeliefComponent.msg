# One Gaussian component of a Gaussian-mixture belief (BeliefState.components):
# weight * N(mean, covariance), in the frame of the BeliefState that holds it.
#
# (Both arrays' lengths start on an 8-byte boundary, after the 8-byte weight, and their
# elements follow 4 bytes of alignment padding. Neither is ever empty: an empty float64[]
# there is where CDR implementations may pad differently, issue 18.)

# The component's weight, in (0, 1]; the weights of a belief's components sum to 1.
float64 weight

# The component's mean (length n, the BeliefState's mean's length).
float64[] mean

# The component's covariance (n x n, row-major, symmetric PSD).
float64[] covariance
