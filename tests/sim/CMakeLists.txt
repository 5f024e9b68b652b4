# Plant and scenario tests (sim/).
