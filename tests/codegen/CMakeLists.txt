# Generator tests (codegen/).
