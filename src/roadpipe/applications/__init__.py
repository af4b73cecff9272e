"""The applications floor: the command line, the workflow's glue (the paper's experiment,
the generalisation set), the survey, the report, the figures and tables.
"""
