"""The v1 grasp-stability dataset format (docs/dataset_format.md) and everything that reads or writes it.

- `layout`: every path and file name of a dataset folder, `FORMAT_VERSION`;
- `files`: whole-or-nothing writes (atomic text, CSV);
- `shards`: the one shard writer, the header check, `read_shard_info`, `ShardReader`;
- `index`: the one ``index.csv`` reader (a validated DataFrame) and writer;
- `attempts`: attempt-metadata rows (object-selection CSVs, rejected sidecars);
- `card`, `viewer`, `candidates`: the dataset card, a sample grid, grasp-selection candidates as a dataset;
- `export`: the dataset as a Hugging Face `datasets` dataset or a parquet index (``python -m
  maniskill_tactile.dataset.export``, extra ``export``).
"""
