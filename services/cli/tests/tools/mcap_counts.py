"""Read an MCAP file with the `mcap` package from PyPI (Foxglove's reader, not ours) through its
index (the summary and chunk indexes: the seeking reader), decode every message's JSON, and
print one JSON object: messages per topic, the attachments' names and the metadata names.
Exits 1, with the reader's error, where the file cannot be read that way."""
import json
import sys

from mcap.reader import make_reader


def main(path):
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        if summary is None:
            sys.exit(f"{path}: no summary")
        counts = {}
        for _schema, channel, message in reader.iter_messages():
            json.loads(message.data)
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
        attachments = [a.name for a in reader.iter_attachments()]
        metadata = [m.name for m in reader.iter_metadata()]
    print(json.dumps({"messages": counts, "attachments": attachments, "metadata": metadata}))


if __name__ == "__main__":
    try:
        main(sys.argv[1])
    except Exception as e:  # the reader's own error, whatever its type
        sys.exit(f"{sys.argv[1]}: {type(e).__name__}: {e}")
