"""The paper's tests of a policy (Sec 4.4, Table 4; Sec 5.3, Table 6): deterministic rollouts,
their statistics and tables, the files an evaluation writes, and loading and exporting trained
policies."""
