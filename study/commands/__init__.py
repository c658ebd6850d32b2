"""Sub-commands of `leapt-study`: each module defines `register(subparsers)`.

`register` adds one sub-parser and sets `func=<callable(args) -> int>` on it.
"""
