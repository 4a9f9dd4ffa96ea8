"""`clothlab bench`: speed charted against accuracy, stability maps, peers side by side.

One module per part (bench_sim, bench_fit, bench_render); common.py holds timing,
machine info, atomic JSON/PNG writing and the defaults record.
"""
