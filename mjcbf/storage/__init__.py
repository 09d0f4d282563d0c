"""The storage of files: user files read with caps, outputs written atomically, the cache."""
