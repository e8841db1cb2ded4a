"""Golden regression data of every paper case (see cases.py, make_golden.py)."""
