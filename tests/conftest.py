import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
# MKL's conditional numerical reproducibility (read when MKL loads, before any PARDISO call):
# PARDISO on two threads otherwise schedules its factorisation and triangular solves
# dynamically, and its results vary in the last bits from run to run (measured on the 'coarse'
# bundle tangent: 2-6 of 40 factor-and-solves differ, 21 of 60 with the other core busy;
# fullfem.solve.pardiso), which the bit-for-bit tests of
# code paths (e.g. an interface factor of 1 is perfect bonding) must not see
os.environ.setdefault("MKL_CBWR", "AUTO")
