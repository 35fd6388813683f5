"""The ctr command line: mechanics, PRB and simulation verbs, topic and bag tools, benchmarks
and the thesis reproduction reports."""
