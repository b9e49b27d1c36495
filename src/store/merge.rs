//! Merging shard files (`memsweep merge`): checks they come from one job (same hashes), are
//! disjoint and together complete, then copies every row into one new file.
