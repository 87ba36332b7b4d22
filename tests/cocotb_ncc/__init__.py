"""cocotb benches of the NCC correlator RTL (run by tests/test_cocotb_ncc.py)."""
