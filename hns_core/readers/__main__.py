"""``python -m hns_core.readers``: print the format catalogue as the Markdown docs/formats.md holds."""

from hns_core.readers import SUPPORTED_FORMATS, formats_markdown

print(formats_markdown(SUPPORTED_FORMATS), end="")
