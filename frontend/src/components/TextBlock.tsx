/**
 * Protocol text (consent form, instructions) as paragraphs and bullet lists:
 * blank lines separate paragraphs, lines starting with "- " or "* " form a
 * list. Built as elements, never as HTML, so protocol text cannot inject markup.
 */
import type { ReactNode } from "react";

export function TextBlock({ text }: { text: string }) {
  const blocks = text
    .replace(/\r\n/g, "\n")
    .split(/\n\s*\n/)
    .map((b) => b.trim())
    .filter(Boolean);
  const out: ReactNode[] = blocks.map((block, i) => {
    const lines = block.split("\n").map((l) => l.trim());
    if (lines.every((l) => /^[-*]\s+/.test(l))) {
      return (
        <ul key={i}>
          {lines.map((l, j) => (
            <li key={j}>{l.replace(/^[-*]\s+/, "")}</li>
          ))}
        </ul>
      );
    }
    if (/^#{1,3}\s+/.test(lines[0] ?? "") && lines.length === 1) {
      return <h2 key={i}>{(lines[0] ?? "").replace(/^#{1,3}\s+/, "")}</h2>;
    }
    return <p key={i}>{lines.join(" ")}</p>;
  });
  return <>{out}</>;
}
