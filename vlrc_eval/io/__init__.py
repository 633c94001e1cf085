"""File readers and writers: datasets, prediction dumps, depth files, results, tables."""
