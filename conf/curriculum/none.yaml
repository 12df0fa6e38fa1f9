# No curriculum besides the `adr` group's tolerance ADR (the paper's setting).
terms: {}
