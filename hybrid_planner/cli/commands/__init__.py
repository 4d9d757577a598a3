"""The command line's commands that are more than a call: each reads its arguments, runs the
library and prints (the library modules below print nothing)."""
