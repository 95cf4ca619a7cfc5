"""The paper's experiments (§6.1 protocol; Tables 2, 4, 5): `pregrasp bench`.

protocol (poses), tables (which planners each table runs), trials (one trial -> a record),
runner (local processes / Ray, resume, limits), results_file (the JSONL), report (rows, ratios,
Markdown), plots (Fig. 5/6-like PNGs), paper (the paper's numbers, data/paper_tables.toml),
progress (stderr).
"""
