"""Reading, writing and checking xlsim workbooks."""
