"""The model of Geyer & Malen (2020), part 2, one module per step of the paper (sections 2.1-2.6).

Pure functions on numpy arrays, SI units, no I/O.
"""
