"""Each field of a parameter dataclass with its meaning, unit and default, where ``help()``
shows them: ``document_fields`` appends the list to the class's docstring, with the defaults
read from the dataclass itself, so the two cannot disagree."""

from __future__ import annotations

from dataclasses import MISSING, fields


def document_fields(docs: dict[str, tuple[str, str]]):
    """A class decorator (above ``@dataclass``): ``docs`` maps every field to (unit, meaning);
    a field without a row, or a row without a field, is a ``TypeError`` at import."""

    def decorate(cls: type) -> type:
        names = [f.name for f in fields(cls)]
        missing = [n for n in names if n not in docs]
        extra = [n for n in docs if n not in names]
        if missing or extra:
            raise TypeError(f"document_fields({cls.__name__}): fields without a row {missing}, "
                            f"rows without a field {extra}")
        lines = ["", "    Fields (name [unit] = default: meaning):", ""]
        for f in fields(cls):
            unit, meaning = docs[f.name]
            default = "required" if f.default is MISSING else repr(f.default)
            lines.append(f"    - {f.name} [{unit}] = {default}: {meaning}")
        cls.__doc__ = (cls.__doc__ or cls.__name__).rstrip() + "\n" + "\n".join(lines) + "\n"
        cls.field_docs = dict(docs)  # (unit, meaning) per field, for other docs to use
        return cls

    return decorate
