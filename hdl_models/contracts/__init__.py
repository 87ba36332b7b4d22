"""The stage contracts: what the bit-accurate model of a stage and its float reference share.

One module per FPGA stage (:mod:`.fft`, :mod:`.fft_match`, :mod:`.warp`, :mod:`.ncc`) holds the
stage's configuration, its result type, its input checks and (where the stage has one) its peak
rule, written once in plain numpy; :mod:`.images` holds the input checks for images. The model
(``hdl_models/<stage>.py``) and the float reference (``frontend/<stage>_ref.py``) both import the
contract, and the float reference imports nothing else of ``hdl_models``: its numbers come from
its own float code, so a bug in a model kernel shows up in the float-vs-fixed comparison instead
of being shared by both sides (``tests/test_structure.py`` enforces it). A model's fast kernel
for a shared rule (the matcher's ``peaks_rows``, the correlator's ``first_max``) is tested
against the contract's plain version. See ``docs/architecture.md``.
"""
