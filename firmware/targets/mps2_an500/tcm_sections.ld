/* No instruction TCM on mps2-an500: nothing to copy (sections.ld). */
_sitcm = 0; _eitcm = 0; _siitcm = 0;
