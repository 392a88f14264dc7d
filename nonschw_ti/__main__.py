import sys

try:
    from .cli import main
except KeyboardInterrupt:  # Ctrl-C while the modules load: one line, as later
    print("nonschw-ti: interrupted", file=sys.stderr)
    sys.exit(130)

sys.exit(main())
