"""``python -m maniskill_tactile.collect.merge out=...``: balance + index + dataset card from the shards."""

from .cli import merge_main

if __name__ == "__main__":
    merge_main()
