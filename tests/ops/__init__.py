"""Operations: service unit, Dockerfile, notify protocol, geodesy, import-plan, check, fence."""
