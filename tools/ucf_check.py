#!/usr/bin/env python3
"""The ucf parser of tools/pin_check.py: pin_check.py ucf CONSTRAINTS NETLIST.json [--top TOP]."""
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import pin_check  # noqa: E402

if __name__ == "__main__":
    pin_check.main("ucf")
