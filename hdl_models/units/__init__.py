"""The arithmetic units: one module per hardware block that several stages instantiate.

=====================  ========================================================================
:mod:`.lod`            leading-one detector (priority encoder): ``msb_index``
:mod:`.rsqrt`          reciprocal square root, two algorithms behind one normalizer: NEWTON
                       (seed ROM + Newton steps) and DIGIT_RECURRENCE (divider + restoring square
                       root, the exact floor); ``RsqrtConfig``, ``RsqrtAlgorithm``
:mod:`.recip`          reciprocal (seed ROM + Newton steps): ``RecipConfig``, the warp's divider
:mod:`.seed_newton`    what the two seed-ROM + Newton units share: ``NewtonUnitConfig``, the ROM
                       cache, the array form, the error-bound samples
:mod:`.params`         the units' choices and bounds that configurations name (no numba):
                       ``RsqrtAlgorithm``, ``MAX_FRAC``, ``MAX_DIGITS_FRAC``
:mod:`.box_sums`       box sums: running column sums (FFT matcher, NCC) and separable
                       reflect-101 line sums (Harris)
=====================  ========================================================================

Each module's docstring gives the unit's datapath, word lengths and accuracy;
``tests/test_units.py`` checks each bit for bit against Python-integer arithmetic. The rsqrt has
vectors of its own through the stage registry (stage ``rsqrt``, :mod:`vectors.stages.rsqrt`: the
``ncc`` section's unit, golden sets for both algorithms), and the NEWTON ones replay through its
RTL, ``rtl/ncc_rsqrt.v`` (``visinav vectors replay``; ``tests/test_rtl_ncc.py``). Nothing is
imported here, so that a stage imports only the units it instantiates.
"""
