/** A participant link as a QR code (for handing a tablet to a participant), drawn as SVG squares. */
import QRCode from "qrcode";
import { useMemo } from "react";

export function QrCode({ text, label }: { text: string; label: string }) {
  const cells = useMemo(() => {
    const { modules } = QRCode.create(text, { errorCorrectionLevel: "M" });
    const dark: Array<[number, number]> = [];
    for (let row = 0; row < modules.size; row += 1) {
      for (let col = 0; col < modules.size; col += 1) {
        if (modules.get(row, col)) dark.push([col, row]);
      }
    }
    return { size: modules.size, dark };
  }, [text]);
  const quiet = 4; // the quiet zone the QR standard asks for, in modules
  const n = cells.size + 2 * quiet;
  return (
    <svg
      className="qr"
      viewBox={`0 0 ${n} ${n}`}
      width={180}
      height={180}
      role="img"
      aria-label={`QR code: ${label}`}
      shapeRendering="crispEdges"
      data-testid="qr-code"
    >
      <rect width={n} height={n} fill="#fff" />
      {cells.dark.map(([x, y]) => (
        <rect key={`${x},${y}`} x={x + quiet} y={y + quiet} width={1} height={1} fill="#000" />
      ))}
    </svg>
  );
}
