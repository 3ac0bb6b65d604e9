"""`python -m evpipe`: see evpipe.app."""

from evpipe.app import main

if __name__ == "__main__":
    main()
