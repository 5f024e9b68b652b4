# Flight-computer program and its HAL backends (cross-compiled; filled by a later issue).
