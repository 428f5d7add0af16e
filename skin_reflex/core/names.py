"""
The names a user chooses among: weight methods, excitations, reactions.

Kept free of numpy, so that the command line's parser can offer them as choices without
importing the mathematics.
"""

METHOD_PAPER = 'paper_eq6'          # the paper's eq. 6
METHOD_REGRESSION = 'regression'    # least squares on the joint motion (core.regression)
WEIGHT_METHODS = (METHOD_PAPER, METHOD_REGRESSION)

SEQUENTIAL = 'sequential'           # each joint in turn, the paper's
SIMULTANEOUS = 'simultaneous'       # every joint at once (needs METHOD_REGRESSION)
EXCITATIONS = (SEQUENTIAL, SIMULTANEOUS)

REACTIONS = ('lateral_eq8', 'normal_dls')
